<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS 2.x (ROS 2 Jazzy) spelling of fastdds_localhost.xml: identical but for heartbeatPeriod
     (Fast DDS 3 calls it heartbeat_period); read through FASTRTPS_DEFAULT_PROFILES_FILE.
     fish_twin's profile for localhost-only discovery (the launcher's default;
     applied by fish_twin/discovery.py in place of rmw_fastrtps's own LOCALHOST set-up).
     - Transports: shared memory, and UDPv4 restricted to the loopback interface. Every UDP socket
       is bound to 127.0.0.1 (rmw's LOCALHOST binds 0.0.0.0 and only announces to localhost); no
       multicast; initial peers are the localhost ports of participant ids 0..31, as rmw does.
     - healthy_check_timeout_ms 100 (default 1000): the wait before a shared-memory port left by
       a dead process is treated as dead. Measured in bench_faults (kill -9 of tail_dynamics under
       respawn): median recovery 2.0 s with the default, 0.7 s with 100 ms.
     - Writers' heartbeat_period 100 ms (default 3 s): a reader that joins a running reliable stream
       waits for the writer's heartbeat before its first sample is delivered; with the default the
       first kill after start-up took 2.0-3.7 s to recover (a probe, 4 runs), with 100 ms 0.65-0.88 s.
     - Announcements as in fastdds_discovery.xml: 20 every 20 ms at start, then every 0.2 s. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>fish_twin_shm</transport_id>
        <type>SHM</type>
        <healthy_check_timeout_ms>100</healthy_check_timeout_ms>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>fish_twin_udp_localhost</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="fish_twin_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>fish_twin_shm</transport_id>
          <transport_id>fish_twin_udp_localhost</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period><sec>0</sec><nanosec>20000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="fish_twin_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
