<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS participant profile of every beam process (beam_msgs_py.middleware).

  A participant announces itself every 0.2 s and is declared gone after 1 s of silence
  (Fast DDS's defaults: 3 s and 20 s). A subscriber killed with SIGKILL leaves its
  shared-memory port behind, and until its participant is declared gone every writer
  matched to it reopens and cleans up that port on each sample it sends: at 800 Hz that
  stalled the plant's loop for the whole 20 s (docs/realtime.md). Any message from a
  participant also counts as a sign of life, so a busy one is never dropped.
  A writer with samples not yet acknowledged asks its readers for an acknowledgement every
  0.1 s (Fast DDS's default: 3 s). A reader acknowledges only when asked, so a node that
  waits for every sample to be acknowledged before it exits (the plant at the end of a run,
  wait_for_all_acked) waited up to 3 s with everything delivered: 1.8 s at the end of a
  Table 4.1 run, 0.1 s with this period.
  Transports are Fast DDS's builtin ones: shared memory between processes of this host,
  UDP for the others.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="beam_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>1</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="beam_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
