/* core/expr.h -- small arithmetic/logical expressions of trigger conditions.
 *
 *   expr    := or
 *   or      := and { ("||" | "or") and }
 *   and     := cmp { ("&&" | "and") cmp }
 *   cmp     := sum [ ("<" | "<=" | ">" | ">=" | "==" | "!=") sum ]
 *   sum     := prod { ("+" | "-") prod }
 *   prod    := unary { ("*" | "/") unary }
 *   unary   := ("-" | "!" | "not") unary | primary
 *   primary := number | name | name "(" [ expr { "," expr } ] ")" | "(" expr ")"
 *
 * Names and calls are bound by the caller (ins_expr_walk): a name or a call
 * the caller takes gets a slot in the value array passed to ins_expr_eval;
 * the kernel itself knows the stateful calls delta(x, N) (x now minus x N
 * evaluations ago; NaN until N earlier values exist), rising(x) and falling(x)
 * (1 at the evaluation where x turns from false to true / true to false), and
 * abs(x).  Truth: nonzero and not NaN.  No MPI, no global state. */
#ifndef INSITU_EXPR_H
#define INSITU_EXPR_H

#include "status.h"

typedef enum ins_expr_kind {
  INS_EX_NUM,
  INS_EX_NAME,
  INS_EX_CALL,
  INS_EX_UNARY,
  INS_EX_BINARY
} ins_expr_kind;

typedef struct ins_expr ins_expr;
struct ins_expr {
  ins_expr_kind kind;
  int op;                 /* UNARY: '-' or '!'; BINARY: an ins_expr_op */
  double num;
  char name[INS_NAME_MAX]; /* NAME, CALL */
  int nargs;
  ins_expr *arg[4];       /* CALL arguments, UNARY/BINARY operands */
  int offset;             /* 0-based character of the node in the text */
  int slot;               /* bound value (-1: not bound) */
  /* state of delta/rising/falling */
  double *ring;
  int ring_n, ring_len, ring_pos;
  double prev;
  bool has_prev;
};

enum ins_expr_op { INS_OP_ADD = 1, INS_OP_SUB, INS_OP_MUL, INS_OP_DIV, INS_OP_LT, INS_OP_LE,
                   INS_OP_GT, INS_OP_GE, INS_OP_EQ, INS_OP_NE, INS_OP_AND, INS_OP_OR };

/* Parse text.  On a syntax error: INS_ERR_CONFIG, e->msg the reason and
 * *err_offset the 0-based character where it was found (the caller adds the
 * file:line:col of the text). */
ins_status ins_expr_parse(ins_err *e, const char *text, ins_expr **out, int *err_offset);
void ins_expr_free(ins_expr **x);
/* Visit every NAME and CALL node not known to the kernel (pre-order).  The
 * visitor may set node->slot; returning an error stops the walk. */
ins_status ins_expr_walk(ins_expr *x, ins_status (*fn)(void *user, ins_expr *node), void *user);
/* Evaluate with the bound values.  Division by zero or an unbound name:
 * INS_ERR_ARG, e->msg the reason, *err_offset its character.  Stateful calls
 * advance their state once per call of ins_expr_eval. */
ins_status ins_expr_eval(ins_err *e, ins_expr *x, const double *values, double *out,
                         int *err_offset);
/* Truth of a value (nonzero and not NaN). */
static inline bool ins_expr_true(double v) { return v == v && v != 0.0; }

#endif
