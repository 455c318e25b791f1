"""`safenight bench <target> --json`: the benchmarks, out of the library packages.

One module per target (`sim`, `filter`, `teleop`, `record`, `policy`, `studio`, `sweep`;
`safety` is the adversarial sweep, `studio.eval.adversarial`), each a function returning a
dict of figures. They
import what they compare against (mink, MuJoCo, a browser) that the libraries themselves must
not: `policy.safety` runs alone on a robot.
"""
