"""What tests and dry runs fly against instead of PX4 (``fakepilot``); not used by the product
modules."""
