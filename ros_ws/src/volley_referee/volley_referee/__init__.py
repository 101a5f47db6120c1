"""The referee of the volley cell: contacts, rally rules, hit reports and the torque audit
(pure Python, ``referee``), and the ``referee`` node that feeds them (``referee_node``)."""
