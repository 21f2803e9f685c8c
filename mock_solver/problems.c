/* problems.c -- the table of problems the mock solver knows. */
#include "mock.h"

#include <string.h>

const mock_problem *const mock_problems[] = {&mock_problem_box, &mock_problem_impact,
                                             &mock_problem_flow, &mock_problem_flow2d, &mock_problem_acoustic, NULL};

const mock_problem *mock_problem_find(const char *name) {
  for (int i = 0; mock_problems[i]; i++)
    if (strcmp(mock_problems[i]->name, name) == 0) return mock_problems[i];
  return NULL;
}
