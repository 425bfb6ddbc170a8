"""Import open3d after preloading libusb, which open3d's CPU wheel links against but does not ship."""

import ctypes

import libusb_package

ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)

import open3d as o3d  # noqa: E402

__all__ = ["o3d"]
