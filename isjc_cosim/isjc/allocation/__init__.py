"""Online robust resource allocation (paper Sec. 4)."""
