"""The simulated device (virtual prototype) and the paper's closed-loop scenarios."""
