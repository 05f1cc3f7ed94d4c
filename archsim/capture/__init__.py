"""Bring your own workload: OpenGL programs captured with apitrace, imported as archsim traces.

apitrace.py reads apitrace's binary format (the container and the call/value grammar); gl.py turns
the GL 1.x calls archsim models into trace commands and lists the others; `archsim import` is
archsim/tools/cli.py's entry to it.
"""
