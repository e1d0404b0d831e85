"""Code generators whose output modules are committed to the repository.

``python -m traffic_opt.codegen.freefix`` regenerates
``traffic_opt/smoothing/_freefix_generated.py`` from a sympy Gröbner basis; ``--check`` exits
1 when the committed file differs. Importing this package does not import sympy.
"""
