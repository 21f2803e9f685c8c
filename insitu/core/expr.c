/* Trigger expressions: a recursive-descent parser and an evaluator (expr.h). */
#include "expr.h"
#include "alloc.h"
#include <ctype.h>
#include <math.h>
#include <stdlib.h>

#define EXPR_MAX_DEPTH 64
#define DELTA_MAX 100000

typedef struct parser {
  const char *s;
  int i;
  int depth;
  ins_err *e;
  int err_at;
} parser;

static ins_status perr(parser *p, int at, const char *fmt, const char *arg) {
  p->err_at = at;
  return INS_ERR(p->e, INS_ERR_CONFIG, fmt, arg);
}

static void skip(parser *p) {
  while (p->s[p->i] == ' ' || p->s[p->i] == '\t') p->i++;
}

static bool word_at(parser *p, const char *w) {
  size_t n = strlen(w);
  return strncmp(p->s + p->i, w, n) == 0 && !isalnum((unsigned char)p->s[p->i + (int)n]) &&
         p->s[p->i + (int)n] != '_';
}

static ins_expr *node(parser *p, ins_expr_kind k, int at) {
  ins_expr *x = ins_calloc(1, sizeof *x);
  if (!x) {
    p->err_at = at;
    INS_ERR(p->e, INS_ERR_NOMEM, "out of memory parsing an expression");
    return NULL;
  }
  x->kind = k;
  x->offset = at;
  x->slot = -1;
  return x;
}

static ins_status parse_or(parser *p, ins_expr **out);

static const char *tok_desc(parser *p, char *buf, size_t n) {
  if (!p->s[p->i]) return "the end of the expression";
  int len = 0;
  while (p->s[p->i + len] && p->s[p->i + len] != ' ' && len < 16) len++;
  snprintf(buf, n, "'%.*s'", len, p->s + p->i);
  return buf;
}

static ins_status parse_primary(parser *p, ins_expr **out) {
  skip(p);
  int at = p->i;
  const char *c = p->s + p->i;
  char buf[40];
  if (*c == '(') {
    p->i++;
    INS_TRY(parse_or(p, out));
    skip(p);
    if (p->s[p->i] != ')') return perr(p, p->i, "expected ')', found %s", tok_desc(p, buf, sizeof buf));
    p->i++;
    return INS_OK;
  }
  if (isdigit((unsigned char)*c) || (*c == '.' && isdigit((unsigned char)c[1]))) {
    char *end;
    double v = strtod(c, &end);
    if (isalpha((unsigned char)*end) || *end == '_')
      return perr(p, at + (int)(end - c), "unexpected %s after a number",
                  (snprintf(buf, sizeof buf, "'%c'", *end), buf));
    ins_expr *x = node(p, INS_EX_NUM, at);
    if (!x) return p->e->status;
    x->num = v;
    p->i += (int)(end - c);
    *out = x;
    return INS_OK;
  }
  if (isalpha((unsigned char)*c) || *c == '_') {
    int n = 0;
    while (isalnum((unsigned char)c[n]) || c[n] == '_' || c[n] == '.') n++;
    if (n >= INS_NAME_MAX) return perr(p, at, "name too long: %s", tok_desc(p, buf, sizeof buf));
    ins_expr *x = node(p, INS_EX_NAME, at);
    if (!x) return p->e->status;
    *out = x;
    memcpy(x->name, c, (size_t)n);
    p->i += n;
    skip(p);
    if (p->s[p->i] != '(') return INS_OK;
    x->kind = INS_EX_CALL;
    p->i++;
    skip(p);
    if (p->s[p->i] == ')') {
      p->i++;
      return INS_OK;
    }
    for (;;) {
      if (x->nargs == 4) return perr(p, p->i, "too many arguments to %s()", x->name);
      INS_TRY(parse_or(p, &x->arg[x->nargs]));
      x->nargs++;
      skip(p);
      if (p->s[p->i] == ',') {
        p->i++;
        continue;
      }
      if (p->s[p->i] == ')') {
        p->i++;
        return INS_OK;
      }
      return perr(p, p->i, "expected ',' or ')', found %s", tok_desc(p, buf, sizeof buf));
    }
  }
  return perr(p, at, "expected a number, a name or '(', found %s", tok_desc(p, buf, sizeof buf));
}

static ins_status parse_unary(parser *p, ins_expr **out) {
  skip(p);
  int at = p->i;
  int op = 0;
  if (p->s[p->i] == '-') op = '-', p->i++;
  else if (p->s[p->i] == '!' && p->s[p->i + 1] != '=') op = '!', p->i++;
  else if (word_at(p, "not")) op = '!', p->i += 3;
  if (!op) return parse_primary(p, out);
  if (++p->depth > EXPR_MAX_DEPTH) return perr(p, at, "expression nested too deeply%s", "");
  ins_expr *x = node(p, INS_EX_UNARY, at);
  if (!x) return p->e->status;
  *out = x;
  x->op = op;
  ins_status st = parse_unary(p, &x->arg[0]);
  p->depth--;
  return st;
}

typedef struct opdef {
  const char *tok;
  int op;
} opdef;

static int match_op(parser *p, const opdef *ops) {
  skip(p);
  for (int k = 0; ops[k].tok; k++) {
    size_t n = strlen(ops[k].tok);
    if (isalpha((unsigned char)ops[k].tok[0]) ? word_at(p, ops[k].tok)
                                              : strncmp(p->s + p->i, ops[k].tok, n) == 0) {
      p->i += (int)n;
      return ops[k].op;
    }
  }
  return 0;
}

static const opdef OR_OPS[] = {{"||", INS_OP_OR}, {"or", INS_OP_OR}, {NULL, 0}};
static const opdef AND_OPS[] = {{"&&", INS_OP_AND}, {"and", INS_OP_AND}, {NULL, 0}};
static const opdef CMP_OPS[] = {{"<=", INS_OP_LE}, {">=", INS_OP_GE}, {"==", INS_OP_EQ},
                                {"!=", INS_OP_NE}, {"<", INS_OP_LT},  {">", INS_OP_GT},
                                {NULL, 0}};
static const opdef SUM_OPS[] = {{"+", INS_OP_ADD}, {"-", INS_OP_SUB}, {NULL, 0}};
static const opdef PROD_OPS[] = {{"*", INS_OP_MUL}, {"/", INS_OP_DIV}, {NULL, 0}};

static ins_status parse_level(parser *p, int level, ins_expr **out);

/* levels: 0 or, 1 and, 2 cmp, 3 sum, 4 prod */
static ins_status parse_level(parser *p, int level, ins_expr **out) {
  static const opdef *const tables[] = {OR_OPS, AND_OPS, CMP_OPS, SUM_OPS, PROD_OPS};
  if (level == 5) return parse_unary(p, out);
  if (++p->depth > EXPR_MAX_DEPTH) return perr(p, p->i, "expression nested too deeply%s", "");
  INS_TRY(parse_level(p, level + 1, out));
  for (;;) {
    int save = p->i;
    skip(p);
    int at = p->i;
    int op = match_op(p, tables[level]);
    if (!op) {
      p->i = save;
      break;
    }
    ins_expr *x = node(p, INS_EX_BINARY, at);
    if (!x) return p->e->status;
    x->op = op;
    x->arg[0] = *out;
    *out = x;
    INS_TRY(parse_level(p, level + 1, &x->arg[1]));
    if (level == 2) break; /* a < b < c is not allowed */
  }
  p->depth--;
  return INS_OK;
}

static ins_status parse_or(parser *p, ins_expr **out) { return parse_level(p, 0, out); }

/* Checks of the kernel's own calls, and constant divisions by zero. */
static ins_status check(parser *p, ins_expr *x) {
  if (!x) return INS_OK;
  for (int k = 0; k < 4; k++) INS_TRY(check(p, x->arg[k]));
  if (x->kind == INS_EX_CALL) {
    if (!strcmp(x->name, "delta")) {
      if (x->nargs != 2 || x->arg[1]->kind != INS_EX_NUM || x->arg[1]->num < 1 ||
          x->arg[1]->num > DELTA_MAX || x->arg[1]->num != floor(x->arg[1]->num))
        return perr(p, x->offset,
                    "%s takes a value and a whole number of steps 1..100000: delta(x, N)",
                    x->name);
      x->ring_n = (int)x->arg[1]->num + 1;
      x->ring = ins_calloc((size_t)x->ring_n, sizeof *x->ring);
      if (!x->ring) return perr(p, x->offset, "out of memory for %s()", x->name);
    } else if (!strcmp(x->name, "rising") || !strcmp(x->name, "falling") ||
               !strcmp(x->name, "abs")) {
      if (x->nargs != 1) return perr(p, x->offset, "%s takes one argument", x->name);
    }
  }
  if (x->kind == INS_EX_BINARY && x->op == INS_OP_DIV && x->arg[1]->kind == INS_EX_NUM &&
      x->arg[1]->num == 0.0)
    return perr(p, x->offset, "division by zero%s", "");
  return INS_OK;
}

ins_status ins_expr_parse(ins_err *e, const char *text, ins_expr **out, int *err_offset) {
  *out = NULL;
  *err_offset = 0;
  parser p = {.s = text ? text : "", .e = e};
  ins_expr *x = NULL;
  ins_status st = parse_or(&p, &x);
  if (st == INS_OK) {
    skip(&p);
    char buf[40];
    if (p.s[p.i]) st = perr(&p, p.i, "unexpected %s", tok_desc(&p, buf, sizeof buf));
  }
  if (st == INS_OK) st = check(&p, x);
  if (st != INS_OK) {
    ins_expr_free(&x);
    *err_offset = p.err_at;
    return st;
  }
  *out = x;
  return INS_OK;
}

void ins_expr_free(ins_expr **px) {
  if (!px || !*px) return;
  ins_expr *x = *px;
  for (int k = 0; k < 4; k++) ins_expr_free(&x->arg[k]);
  ins_free(x->ring);
  ins_free(x);
  *px = NULL;
}

static bool kernel_call(const ins_expr *x) {
  return x->kind == INS_EX_CALL && (!strcmp(x->name, "delta") || !strcmp(x->name, "rising") ||
                                    !strcmp(x->name, "falling") || !strcmp(x->name, "abs"));
}

ins_status ins_expr_walk(ins_expr *x, ins_status (*fn)(void *user, ins_expr *node), void *user) {
  if (!x) return INS_OK;
  if (x->kind == INS_EX_NAME || (x->kind == INS_EX_CALL && !kernel_call(x))) {
    INS_TRY(fn(user, x));
    if (x->slot >= 0) return INS_OK; /* a bound call's arguments are the caller's */
  }
  for (int k = 0; k < 4; k++) INS_TRY(ins_expr_walk(x->arg[k], fn, user));
  return INS_OK;
}

static ins_status eval(ins_err *e, ins_expr *x, const double *v, double *out, int *at) {
  double a = 0, b = 0;
  switch (x->kind) {
  case INS_EX_NUM:
    *out = x->num;
    return INS_OK;
  case INS_EX_NAME:
  case INS_EX_CALL:
    if (x->slot >= 0) {
      *out = v[x->slot];
      return INS_OK;
    }
    if (x->kind == INS_EX_NAME || !kernel_call(x)) {
      *at = x->offset;
      return INS_ERR(e, INS_ERR_ARG, "unknown name '%s'", x->name);
    }
    INS_TRY(eval(e, x->arg[0], v, &a, at));
    if (!strcmp(x->name, "abs")) {
      *out = fabs(a);
    } else if (!strcmp(x->name, "delta")) {
      x->ring[x->ring_pos] = a;
      x->ring_pos = (x->ring_pos + 1) % x->ring_n;
      if (x->ring_len < x->ring_n) x->ring_len++;
      /* the oldest kept value is N evaluations back once the ring is full */
      *out = x->ring_len == x->ring_n ? a - x->ring[x->ring_pos] : NAN;
    } else {
      bool now = ins_expr_true(a);
      bool was = x->has_prev && ins_expr_true(x->prev);
      *out = !strcmp(x->name, "rising") ? (x->has_prev && now && !was)
                                        : (x->has_prev && !now && was);
      x->prev = a;
      x->has_prev = true;
    }
    return INS_OK;
  case INS_EX_UNARY:
    INS_TRY(eval(e, x->arg[0], v, &a, at));
    *out = x->op == '-' ? -a : !ins_expr_true(a);
    return INS_OK;
  case INS_EX_BINARY:
    /* both sides always: the state of delta/rising/falling advances every step */
    INS_TRY(eval(e, x->arg[0], v, &a, at));
    INS_TRY(eval(e, x->arg[1], v, &b, at));
    switch (x->op) {
    case INS_OP_ADD: *out = a + b; break;
    case INS_OP_SUB: *out = a - b; break;
    case INS_OP_MUL: *out = a * b; break;
    case INS_OP_DIV:
      if (b == 0.0) {
        *at = x->offset;
        return INS_ERR(e, INS_ERR_ARG, "division by zero");
      }
      *out = a / b;
      break;
    case INS_OP_LT: *out = a < b; break;
    case INS_OP_LE: *out = a <= b; break;
    case INS_OP_GT: *out = a > b; break;
    case INS_OP_GE: *out = a >= b; break;
    case INS_OP_EQ: *out = a == b; break;
    case INS_OP_NE: *out = a != b; break;
    case INS_OP_AND: *out = ins_expr_true(a) && ins_expr_true(b); break;
    case INS_OP_OR: *out = ins_expr_true(a) || ins_expr_true(b); break;
    default: *out = NAN;
    }
    return INS_OK;
  }
  return INS_OK;
}

ins_status ins_expr_eval(ins_err *e, ins_expr *x, const double *values, double *out,
                         int *err_offset) {
  *out = NAN;
  *err_offset = 0;
  if (!x) return INS_ERR(e, INS_ERR_ARG, "empty expression");
  return eval(e, x, values, out, err_offset);
}
