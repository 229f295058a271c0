<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS default participant profile for the VPG graph: the default shared-memory segment
     (about 512 KB) is smaller than one 640x480 frame, so images would fall back to fragmented
     UDP. A 16 MiB SHM segment plus UDPv4 (for other hosts) keeps frames on shared memory. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>vpg_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>vpg_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="vpg_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>vpg_shm</transport_id>
          <transport_id>vpg_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
