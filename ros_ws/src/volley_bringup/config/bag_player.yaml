# Parameters of volley_bringup/bag_player (issue #6): replays a rosbag2 bag with its recorded
# timing. `volley bag play BAG ...` passes this file and its options on top. Defaults here
# equal the node's declared defaults.
/**/bag_player:
  ros__parameters:
    bag: ""                       # bag directory (required)
    rate: 1.0                     # speed factor: 2.0 plays twice as fast
    loop: false                   # start over at the end
    topics: [""]                  # [""]: every recorded topic (except /clock, see clock)
    start_offset: 0.0             # s into the bag
    clock: false                  # publish /clock: the recorded one, else bag time at clock_rate
    clock_rate: 100.0             # Hz of the synthesised /clock (bag without /clock)
    delay: 0.0                    # wall s to wait before playing
    wait_for_subscribers: 0.0     # wait up to this many s until each played topic has a subscriber
