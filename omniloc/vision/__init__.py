"""Beacon detection in RGB-D images: segmentation, blobs, grouping, decoding, measurement."""
