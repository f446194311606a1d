"""Domains: the geography of a case's grid (a basin, lonlat, the Arctic).

``base.py`` holds the one :class:`~.base.Domain` interface and :func:`~.base.make_domain`,
the only reader of ``domain.kind`` outside the key's checks; ``lonlat.py`` and
``arctic.py`` the geographies behind it.  Nothing is imported here, so that the output
and the pictures can ask a domain class without loading the geography."""
