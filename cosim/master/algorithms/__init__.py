"""How the instances advance: fixed-step Jacobi and Gauss-Seidel, error-controlled steps with rollback, the
order from the declared dependencies, and event-exact communication points."""
