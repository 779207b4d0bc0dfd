<?xml version="1.0" encoding="UTF-8" ?>
<!-- Loaded by motion_synth_node.node.main() unless FASTDDS_DEFAULT_PROFILES_FILE is set: Fast DDS
     allocates each sample as it comes and frees it (DYNAMIC), instead of keeping a buffer per history
     slot sized to the largest message ever received (rmw_fastrtps' PREALLOCATED_WITH_REALLOC), so
     hostile 2 MB messages do not grow the node for good. ROS QoS set in code still apply. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_reader profile_name="default_reader" is_default_profile="true">
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_reader>
    <data_writer profile_name="default_writer" is_default_profile="true">
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>
  </profiles>
</dds>
