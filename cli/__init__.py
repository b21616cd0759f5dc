"""The thin `idrl` command layer (installed as `idrl_cli`): parse, build a config, call the library."""
