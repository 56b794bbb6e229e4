"""Pixar's ARKit compliance rules (``usdchecker --arkit``) on USDZ files: a manual check, not part of the tests.

usd-core 26.11 (the project's pin) replaced the old ``UsdUtils.ComplianceChecker`` and its ARKit rules by
``pxr.UsdValidation``, which the tests run; the ARKit rules (allowed prim types, UsdPreviewSurface shaders only,
usdz encapsulation and file types, layer formats, material bindings) are only in older releases. Run this with
usd-core 24.11 in a scratch virtualenv, not the project's:

    python3.11 -m venv /tmp/usd24 && /tmp/usd24/bin/pip install usd-core==24.11
    /tmp/usd24/bin/python tools/usd/arkit_check.py OUT.usdz [...]

ShaderPropertyTypeConformanceChecker is left out: in the 24.11 wheel it raises (usdHydra's shaderDefs.usda is not
shipped in it); 26.11's UsdValidation ``ShaderSdrCompliance`` covers the same rule. Exit 1 if any file fails.
"""

from __future__ import annotations

import sys

from pxr import UsdUtils
from pxr.UsdUtils import complianceChecker


def main(paths: list[str]) -> int:
    failed = False
    for path in paths:
        checker = UsdUtils.ComplianceChecker(arkit=True, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                                             skipVariants=False, verbose=False)
        checker._rules = [rule for rule in checker._rules
                          if not isinstance(rule, complianceChecker.ShaderPropertyTypeConformanceChecker)]
        checker.CheckCompliance(path)
        problems = checker.GetErrors() + checker.GetFailedChecks()
        failed |= bool(problems)
        print(f"{path}: {len(checker._rules)} rules, {len(problems)} failed, {len(checker.GetWarnings())} warnings")
        for line in problems + checker.GetWarnings():
            print(f"  {line}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
