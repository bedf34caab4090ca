expert:
  rho: -1
