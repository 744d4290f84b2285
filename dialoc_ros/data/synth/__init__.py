"""The synthetic WAY benchmark: buildings, renders, navigation graphs, dialogs."""
