"""ringfence package."""
