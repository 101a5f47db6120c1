"""The 1 kHz computed-torque + PD controller of the volley cell (ct_pd_controller)."""
