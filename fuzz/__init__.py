"""Fuzzing harnesses (issue 14): libFuzzer in C for the FMI 2/3 APIs, atheris for the Python decoders."""
