"""Experiments: the paper's validation, the noise sweep, the robustness grid, the speed table."""
