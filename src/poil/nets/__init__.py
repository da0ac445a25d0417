"""Networks and policy heads shared by every algorithm."""
