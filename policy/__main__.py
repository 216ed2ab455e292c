from policy.cli.main import entry

entry()
