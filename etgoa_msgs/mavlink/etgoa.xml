<?xml version="1.0"?>
<!--
  etgoa: the grid rover's per-step sensing and the lockstep acknowledgement, on top of
  ArduPilot's dialect. Message ids 53100-53102 lie outside every range that common.xml,
  ardupilotmega.xml and the vendor dialects pymavlink ships use (checked against all.xml).
  Regenerate etgoa.py with `python -m sitl_sim.services.generate` after editing this file.
  The contract is documented in docs/mavlink.md.
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <dialect>3</dialect>
  <enums>
    <enum name="ETGOA_SENSOR_FLAGS" bitmask="true">
      <description>State bits of one ETGOA_SENSOR frame.</description>
      <entry value="1" name="ETGOA_SENSOR_FLAGS_IN_DUST">
        <description>The vehicle's cell lies inside a dust zone (its actions may slip, its position sensor is degraded).</description>
      </entry>
      <entry value="2" name="ETGOA_SENSOR_FLAGS_CRATER_HIT">
        <description>This step entered a crater (hits was incremented).</description>
      </entry>
      <entry value="4" name="ETGOA_SENSOR_FLAGS_REACHED">
        <description>This step ended within reach of the vehicle's current navigation target.</description>
      </entry>
      <entry value="8" name="ETGOA_SENSOR_FLAGS_BROKEN">
        <description>The vehicle has taken its breaking number of crater hits; it no longer moves.</description>
      </entry>
      <entry value="16" name="ETGOA_SENSOR_FLAGS_EPISODE_OVER">
        <description>The episode has ended (last step or broken); no further steps will happen.</description>
      </entry>
      <entry value="32" name="ETGOA_SENSOR_FLAGS_LOCKSTEP">
        <description>The vehicle runs in lockstep: it takes the next step only after ETGOA_STEP_ACK for this step.</description>
      </entry>
      <entry value="64" name="ETGOA_SENSOR_FLAGS_ARMED">
        <description>The vehicle is armed (the episode clock runs only while armed).</description>
      </entry>
    </enum>
    <enum name="ETGOA_HAZARD_KIND">
      <description>Kind of a detected hazard.</description>
      <entry value="0" name="ETGOA_HAZARD_KIND_CRATER">
        <description>Crater: entering a cell with distance to the centre below the radius is a hit.</description>
      </entry>
      <entry value="1" name="ETGOA_HAZARD_KIND_DUST">
        <description>Dust zone: inside it actions slip and the position sensor is degraded.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="53100" name="ETGOA_SENSOR">
      <description>The vehicle's sensor frame after one grid step, sent once per step to every link (and again while a lockstep acknowledgement is outstanding). Positions are grid cells: x to the east, y to the north, cell (0, 0) at the spec's origin.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since the simulator started).</field>
      <field type="uint32_t" name="step">Grid step this frame reports (0 = the state after reset).</field>
      <field type="float" name="x">Measured position east, in cells (the true cell plus sensor noise inside dust).</field>
      <field type="float" name="y">Measured position north, in cells.</field>
      <field type="uint16_t" name="craters">Craters within the field of view (distance to centre at most radius + FOV radius).</field>
      <field type="uint16_t" name="dust">Dust zones within the field of view.</field>
      <field type="uint16_t" name="hits">Crater hits since the episode started.</field>
      <field type="uint16_t" name="n_detections">Number of hazards detected this step, sent in ETGOA_DETECTIONS messages with the same step.</field>
      <field type="uint8_t" name="flags" enum="ETGOA_SENSOR_FLAGS" display="bitmask">State bits.</field>
      <field type="int8_t" name="goal">Index of the spec goal whose policy drives the vehicle this step, -1 for none.</field>
    </message>
    <message id="53101" name="ETGOA_DETECTIONS">
      <description>Up to 16 of the hazards detected at one step; a step with n_detections hazards sends ceil(n_detections / 16) of these (none when zero), entries first .. first + count - 1.</description>
      <field type="uint32_t" name="step">Grid step of the ETGOA_SENSOR frame these detections belong to.</field>
      <field type="uint16_t" name="total">Total detections at this step (equals ETGOA_SENSOR.n_detections).</field>
      <field type="uint16_t" name="first">Index of the first entry of this message within the step's detections.</field>
      <field type="uint8_t" name="count">Entries used in the arrays below (1..16).</field>
      <field type="uint8_t[16]" name="kind" enum="ETGOA_HAZARD_KIND">Hazard kind per entry.</field>
      <field type="float[16]" name="x">Hazard centre east, in cells.</field>
      <field type="float[16]" name="y">Hazard centre north, in cells.</field>
      <field type="float[16]" name="radius">Hazard radius, in cells.</field>
    </message>
    <message id="53102" name="ETGOA_STEP_ACK">
      <description>Lockstep acknowledgement from the companion: it has received the ETGOA_SENSOR frame of this step (and all its detections) and has sent, and seen acknowledged, every command it wants applied before the next step. The vehicle takes the next step only after this.</description>
      <field type="uint8_t" name="target_system">System ID of the vehicle.</field>
      <field type="uint8_t" name="target_component">Component ID of the vehicle (1, the autopilot).</field>
      <field type="uint32_t" name="step">The step being acknowledged (ETGOA_SENSOR.step).</field>
    </message>
  </messages>
</mavlink>
