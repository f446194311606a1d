from .driver.cli import entry

entry()
