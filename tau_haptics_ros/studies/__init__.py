"""Studies: what evaluates the layers below (device, controllers) and is never imported by them."""
