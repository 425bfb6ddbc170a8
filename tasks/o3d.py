"""open3d, imported after preloading libusb (the CPU wheel links it but does not ship it)."""

import ctypes

import libusb_package

ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)

import open3d as o3d  # noqa: E402

__all__ = ["o3d"]
