<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile without shared memory: every sample goes over UDPv4, as it must
     between hosts (cells on one machine, the learner on another). `vpg launch --transport udp`
     uses it, so a one-machine test moves heightmaps and weights the way a fleet's network does.
     Large messages (a 350 kB heightmap, a 900 kB image) are fragmented; the socket buffers are
     raised so that a burst of fragments is not dropped by the kernel. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>vpg_udp_only</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="vpg_participant_udp" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>vpg_udp_only</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
