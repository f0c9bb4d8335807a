"""The README's API example runs as written."""

import os
import re

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")


def test_readme_python_example_runs():
    text = open(README, encoding="utf-8").read()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has a Python example"
    namespace: dict = {}
    (block,) = [b for b in blocks if "mavkin import kinematics" in b]
    exec(compile(block, "README.md", "exec"), namespace)
    k, C = namespace["k"], namespace["C"]
    assert abs(k.euler_to_dcm(k.dcm_to_euler(C, "123"), "123") - C).max() < 1e-14
    assert namespace["qs"].shape == (100_000, 4)
