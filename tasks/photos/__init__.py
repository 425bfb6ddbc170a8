"""User photos of objects: safe loading, the photos table, and links to map instances."""

from tasks.photos.folder import PhotoEntry, PhotosTable, photos_table, scan_photo_folder
from tasks.photos.links import (
    Link,
    RetrievalLinking,
    apply_overrides,
    link_by_ground_truth,
    link_by_retrieval,
    links_table,
    read_link_overrides,
)
from tasks.photos.loading import LoadedPhoto, PhotoError, load_photo

__all__ = [
    "Link",
    "LoadedPhoto",
    "PhotoEntry",
    "PhotoError",
    "PhotosTable",
    "RetrievalLinking",
    "apply_overrides",
    "link_by_ground_truth",
    "link_by_retrieval",
    "links_table",
    "load_photo",
    "photos_table",
    "read_link_overrides",
    "scan_photo_folder",
]
