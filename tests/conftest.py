import jax

# float64 for finite-difference checks and tight comparisons (equinox / diffrax style)
jax.config.update("jax_enable_x64", True)
