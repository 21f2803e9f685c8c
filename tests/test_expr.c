/* Tests for insitu/core/expr.c: precedence, truth, the stateful calls
 * delta/rising/falling, and the character offsets of every kind of error. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>

#include <cmocka.h>

#include "expr.h"

/* Bind every name to slot 0 (x) or 1 (y); other names stay unbound. */
static ins_status bind_xy(void *user, ins_expr *n) {
  (void)user;
  if (!strcmp(n->name, "x")) n->slot = 0;
  if (!strcmp(n->name, "y")) n->slot = 1;
  return INS_OK;
}

static double eval_once(const char *text, double x, double y) {
  ins_err e = {0};
  ins_expr *ex = NULL;
  int at = -1;
  assert_int_equal(ins_expr_parse(&e, text, &ex, &at), INS_OK);
  assert_int_equal(ins_expr_walk(ex, bind_xy, NULL), INS_OK);
  double v[2] = {x, y}, out = 0;
  assert_int_equal(ins_expr_eval(&e, ex, v, &out, &at), INS_OK);
  ins_expr_free(&ex);
  return out;
}

static void test_arithmetic(void **s) {
  (void)s;
  assert_true(eval_once("1 + 2 * 3", 0, 0) == 7);
  assert_true(eval_once("(1 + 2) * 3", 0, 0) == 9);
  assert_true(eval_once("-x - -y", 4, 6) == 2);
  assert_true(eval_once("8 / 2 / 2", 0, 0) == 2);
  assert_true(eval_once("x > 0.3 && y <= 2 || 0", 0.31, 2) == 1);
  assert_true(eval_once("x > 0.3 and not (y == 2)", 0.31, 2) == 0);
  assert_true(eval_once("!x", 0, 0) == 1);
  assert_true(eval_once("abs(x - y)", 1, 4) == 3);
  assert_true(eval_once("1e-3 * 1000 != 1", 0, 0) == 0);
  assert_true(ins_expr_true(NAN) == false);
}

static void test_stateful(void **s) {
  (void)s;
  ins_err e = {0};
  ins_expr *d = NULL, *r = NULL;
  int at;
  assert_int_equal(ins_expr_parse(&e, "delta(x, 2)", &d, &at), INS_OK);
  assert_int_equal(ins_expr_parse(&e, "rising(x > 1) + 2 * falling(x > 1)", &r, &at), INS_OK);
  assert_int_equal(ins_expr_walk(d, bind_xy, NULL), INS_OK);
  assert_int_equal(ins_expr_walk(r, bind_xy, NULL), INS_OK);
  const double xs[6] = {0, 1, 3, 6, 0, 0};
  const double rise_fall[6] = {0, 0, 1, 0, 2, 0};
  for (int k = 0; k < 6; k++) {
    double v[2] = {xs[k], 0}, out;
    assert_int_equal(ins_expr_eval(&e, d, v, &out, &at), INS_OK);
    if (k < 2) assert_true(isnan(out)); /* two earlier values needed */
    else assert_true(out == xs[k] - xs[k - 2]);
    assert_int_equal(ins_expr_eval(&e, r, v, &out, &at), INS_OK);
    assert_true(out == rise_fall[k]);
  }
  ins_expr_free(&d);
  ins_expr_free(&r);
}

static void expect_error(const char *text, int offset, const char *msg) {
  ins_err e = {0};
  ins_expr *x = NULL;
  int at = -1;
  assert_int_equal(ins_expr_parse(&e, text, &x, &at), INS_ERR_CONFIG);
  assert_null(x);
  assert_int_equal(at, offset);
  assert_string_equal(e.msg, msg);
}

static void test_errors(void **s) {
  (void)s;
  expect_error("x > ", 4, "expected a number, a name or '(', found the end of the expression");
  expect_error("(x + 1", 6, "expected ')', found the end of the expression");
  expect_error("x 1", 2, "unexpected '1'");
  expect_error("3x", 1, "unexpected 'x' after a number");
  expect_error("x / 0", 2, "division by zero");
  expect_error("delta(x)", 0, "delta takes a value and a whole number of steps 1..100000: delta(x, N)");
  expect_error("delta(x, 1.5)", 0, "delta takes a value and a whole number of steps 1..100000: delta(x, N)");
  expect_error("rising(x, y)", 0, "rising takes one argument");
  expect_error("f(x,", 4, "expected a number, a name or '(', found the end of the expression");
  expect_error("", 0, "expected a number, a name or '(', found the end of the expression");
  /* run time: division by zero and an unbound name, located */
  ins_err e = {0};
  ins_expr *x = NULL;
  int at;
  assert_int_equal(ins_expr_parse(&e, "1 + x / y", &x, &at), INS_OK);
  assert_int_equal(ins_expr_walk(x, bind_xy, NULL), INS_OK);
  double v[2] = {1, 0}, out;
  assert_int_equal(ins_expr_eval(&e, x, v, &out, &at), INS_ERR_ARG);
  assert_int_equal(at, 6);
  assert_string_equal(e.msg, "division by zero");
  ins_expr_free(&x);
  assert_int_equal(ins_expr_parse(&e, "x + zz", &x, &at), INS_OK);
  assert_int_equal(ins_expr_walk(x, bind_xy, NULL), INS_OK);
  assert_int_equal(ins_expr_eval(&e, x, v, &out, &at), INS_ERR_ARG);
  assert_int_equal(at, 4);
  ins_expr_free(&x);
  /* deep nesting is refused, not a stack overflow */
  char deep[400];
  for (int i = 0; i < 300; i++) deep[i] = '(';
  deep[300] = '1';
  deep[301] = 0;
  assert_int_equal(ins_expr_parse(&e, deep, &x, &at), INS_ERR_CONFIG);
  assert_null(x);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_arithmetic),
      cmocka_unit_test(test_stateful),
      cmocka_unit_test(test_errors),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
