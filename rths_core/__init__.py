"""The shared library of rths: config, numerics, ground motion, metrics, the structure model,
events and OS-scheduling helpers. No network; imports only protocol/ and plant_emulators/."""
