"""The `muc-ros` command and its sub-commands, on top of everything."""
