"""slipplan: the fastest velocity profile that keeps a robot's load from slipping."""
