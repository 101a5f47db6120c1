# Parameters every node of the cell except air_table_sim gets (cells.cell_node() passes
# this file first): the sim owns time and publishes /clock, everybody else follows it
# (DESIGN.md §5, §6). Never pass this file to the sim itself.
/**:
  ros__parameters:
    use_sim_time: true
