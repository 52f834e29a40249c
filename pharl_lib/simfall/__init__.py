"""SimFall: the built-in MuJoCo-simulated fall benchmark (paper §4.1): scenes, scenarios, rendering, generator."""
