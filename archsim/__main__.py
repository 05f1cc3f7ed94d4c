from archsim.tools.cli import entry

entry()
