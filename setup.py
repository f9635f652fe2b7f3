"""Maps ``blocks/`` to the package ``flowears.blocks`` (no top-level ``blocks`` module), and builds the block
library's C kernels (``flowears.blocks._native``; optional: without a compiler the numpy paths run)."""

from setuptools import Extension, find_packages, setup

packages = ["flowears"] + [f"flowears.{p}" for p in find_packages("flowears")]
packages += ["flowears.blocks"] + [f"flowears.blocks.{p}" for p in find_packages("blocks")]
package_dir = {"flowears": "flowears", "flowears.blocks": "blocks"}

# -ffp-contract=off: no fused multiply-adds, so the kernel rounds as numpy does (the same bits; tests compare);
# -fno-math-errno: sqrt need not set errno, so loops with a sqrt can be vectorized (the same correctly rounded values)
native = Extension("flowears.blocks._native", ["blocks/_native.c", "blocks/loc/_refine.c", "blocks/loc/_front.c",
                                              "blocks/sep/_average.c",
                                              "blocks/sep/_gss.c", "blocks/sep/_postfilter.c",
                                              "blocks/track/_kalman.c", "blocks/dsp/_ola.c",
                                              "blocks/noise/_noise.c"],
                   optional=True, extra_compile_args=["-O3", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno"])

setup(packages=packages, package_dir=package_dir, ext_modules=[native])
