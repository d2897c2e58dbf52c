"""Solver back-ends of the muscle-recruitment problem.

The recruitment problem is a QP with a diagonal Hessian, ~30 equality rows and box bounds on
~4,000 variables (`DiagonalQP`). `dual_newton` is the structure-exploiting hot path; `reference`
wraps ProxSuite, Clarabel and OSQP on the same QP; `sqp` turns a polynomial criterion into a
sequence of such QPs, whichever back-end solves them.
"""
