"""Point the ROS message wheels' exported CMake targets at this interpreter.

The wheels were built in a manylinux container; their `*__rosidl_generator_pyExport.cmake` files name
`/opt/python/cp311-cp311/include/python3.11` and a numpy include dir under `/opt/python/...`, which do
not exist here. Rewrite both to this venv's Python include dir and numpy's. Idempotent.
Usage: python scripts/patch_ros_cmake.py VENV
"""

import glob
import os
import re
import sys
import sysconfig

import numpy


def main(venv: str) -> int:
    python_include = sysconfig.get_paths()["include"]
    if not os.path.exists(os.path.join(python_include, "Python.h")):
        print(f"patch_ros_cmake: no Python.h in {python_include}; install the Python headers", file=sys.stderr)
        return 1
    numpy_include = numpy.get_include()
    pattern = os.path.join(venv, "share", "*", "cmake", "*__rosidl_generator_pyExport.cmake")
    changed = 0
    for path in glob.glob(pattern):
        with open(path, encoding="utf-8") as f:
            text = f.read()
        new = re.sub(r"/opt/python/[^;\"]*?/site-packages/numpy/_core/include", numpy_include, text)
        new = re.sub(r"/opt/python/[^;\"]*?/site-packages/numpy/core/include", numpy_include, new)
        new = re.sub(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+", python_include, new)
        if new != text:
            with open(path, "w", encoding="utf-8") as f:
                f.write(new)
            changed += 1
    print(f"[setup] patched {changed} CMake export file(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
