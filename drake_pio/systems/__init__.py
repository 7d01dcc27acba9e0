"""Drake systems: observers, plants, controllers (import the submodule you need)."""
