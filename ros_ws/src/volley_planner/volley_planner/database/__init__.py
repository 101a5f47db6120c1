"""The offline motion database: optimal motions (IPOPT) and their storage."""
