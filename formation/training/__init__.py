"""The training loop and what plugs into it: callbacks, policy selection by a paired test, the stop once learned."""
