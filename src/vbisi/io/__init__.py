"""Files: runs, results, configuration, presets, profiles, sessions."""
