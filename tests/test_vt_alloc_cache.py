"""The allocation's compiled kernels are cached on disk stamped with every source of the package
(firmware/allocation/kernel_cache.py): numba's own stamp is the function's file only, and a cached
entry point (min_power._solve) holds its callees from the other modules, so an edit of
partition_newton.py alone ran the previous stage 1 until the cache was deleted."""
from __future__ import annotations

import shutil

from firmware.allocation import cone_ipm, kernel_cache, min_power, partition_newton, vector_thrust


def test_every_kernel_of_the_package_is_stamped_with_the_whole_package():
    kernels = [min_power._solve, min_power._stages, vector_thrust._allocate, partition_newton.partition_newton,
               cone_ipm.newton_step]
    for kernel in kernels:
        locator = kernel._cache._impl.locator
        assert isinstance(locator, kernel_cache.PackageStampLocator), kernel
        assert locator.get_source_stamp() == kernel_cache.sources_stamp(kernel_cache.PACKAGE)


def test_the_stamp_changes_with_a_callee_s_source_not_only_the_entry_point_s(tmp_path):
    for path in kernel_cache.PACKAGE.glob("*.py"):
        shutil.copy(path, tmp_path / path.name)
    before = kernel_cache.sources_stamp(tmp_path)
    callee = tmp_path / "partition_newton.py"
    callee.write_text(callee.read_text().replace("STALL_STEPS = 3", "STALL_STEPS = 4"))
    assert kernel_cache.sources_stamp(tmp_path) != before
