"""What delta-cosim exports for other FMI tools: controller FMUs of the laws (``law export``), the
reference trajectory as an FMU, and SSP archives of a whole closed loop (``scenario export``)."""
