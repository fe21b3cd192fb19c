<?xml version="1.0"?>
<!-- sarpilot: observer reports to a search-and-rescue drone and its search status back.
     Message ids 42500-42502 are used by no dialect shipped with MAVLink (common.xml,
     ardupilotmega.xml and the rest of message_definitions/v1.0). MAVLink 2 only. -->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="SARPILOT_PHASE">
      <description>Where the search mission is.</description>
      <entry value="0" name="SARPILOT_PHASE_WAITING_FOR_VEHICLE"><description>No autopilot heard yet.</description></entry>
      <entry value="1" name="SARPILOT_PHASE_PREFLIGHT"><description>On the ground, waiting for GPS, home and the start.</description></entry>
      <entry value="2" name="SARPILOT_PHASE_TAKING_OFF"><description>Arming and climbing to the search altitude.</description></entry>
      <entry value="3" name="SARPILOT_PHASE_PATROL"><description>Lawn-mower patrol, no report yet.</description></entry>
      <entry value="4" name="SARPILOT_PHASE_DASH"><description>Flying to the reported point.</description></entry>
      <entry value="5" name="SARPILOT_PHASE_SEARCH"><description>Searching around the report in priority order.</description></entry>
      <entry value="6" name="SARPILOT_PHASE_FOUND"><description>Survivor detected: hovering over them.</description></entry>
      <entry value="7" name="SARPILOT_PHASE_LINK_LOST"><description>Autopilot link lost: setpoints stopped.</description></entry>
      <entry value="8" name="SARPILOT_PHASE_RETURNING"><description>Return to launch commanded.</description></entry>
      <entry value="9" name="SARPILOT_PHASE_RETURNING_BY_SETPOINTS"><description>Return to launch refused: flying home by setpoints.</description></entry>
      <entry value="10" name="SARPILOT_PHASE_LANDING"><description>Landing.</description></entry>
      <entry value="11" name="SARPILOT_PHASE_LANDED"><description>Landed after a mission.</description></entry>
      <entry value="12" name="SARPILOT_PHASE_TAKEN_OVER"><description>The pilot or the autopilot's own failsafe took the vehicle out of offboard/guided: sarpilot commands nothing until control is given back or the operator resumes.</description></entry>
      <entry value="13" name="SARPILOT_PHASE_CONFIRMING"><description>A detection: over its estimated point, waiting for the operator's confirm or reject (SAR_DETECTION).</description></entry>
    </enum>
    <enum name="SARPILOT_OPERATOR_COMMAND">
      <description>param1 of MAV_CMD_USER_2 sent to sarpilot (component 191).</description>
      <entry value="1" name="SARPILOT_OPERATOR_START"><description>Start the mission (take off and patrol).</description></entry>
      <entry value="2" name="SARPILOT_OPERATOR_ABORT"><description>Abort the search and return home.</description></entry>
      <entry value="3" name="SARPILOT_OPERATOR_RESUME"><description>Resume the search after the autopilot link came back, or after a takeover.</description></entry>
      <entry value="4" name="SARPILOT_OPERATOR_RELOAD_AREA"><description>Read the search area again: the autopilot's geofence (area = "fence") or the area file (area = "file"). A changed area is replanned in flight.</description></entry>
      <entry value="5" name="SARPILOT_OPERATOR_CONFIRM"><description>The detection whose id is param2 (SAR_DETECTION id) is a survivor.</description></entry>
      <entry value="6" name="SARPILOT_OPERATOR_REJECT"><description>The detection whose id is param2 is a false alarm: its zone counts as searched and empty for a while.</description></entry>
    </enum>
    <enum name="SARPILOT_DETECTION_STATE">
      <description>Where a detection's question to the operator stands.</description>
      <entry value="0" name="SARPILOT_DETECTION_CONFIRMING"><description>The drone is over it, waiting for the answer.</description></entry>
      <entry value="1" name="SARPILOT_DETECTION_UNCONFIRMED"><description>Nobody answered in time; it may still be answered by id.</description></entry>
      <entry value="2" name="SARPILOT_DETECTION_CONFIRMED"><description>Confirmed: a survivor.</description></entry>
      <entry value="3" name="SARPILOT_DETECTION_REJECTED"><description>Rejected: a false alarm.</description></entry>
      <entry value="4" name="SARPILOT_DETECTION_QUEUED"><description>It came while another was asked about: asked next; it may be answered by id before.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="42500" name="OBSERVER_REPORT">
      <description>An on-ground observer saw a survivor. Sent by a ground station to the drone's sarpilot (target component 191). Optional values are NaN when not known.</description>
      <field type="uint8_t" name="target_system">System ID of the drone.</field>
      <field type="uint8_t" name="target_component">Component ID of sarpilot (191, MAV_COMP_ID_ONBOARD_COMPUTER).</field>
      <field type="uint32_t" name="observer_id">Who reports: one id per observer.</field>
      <field type="uint32_t" name="sequence">Increases with every report of this observer; repeats are rejected.</field>
      <field type="uint64_t" name="time_usec" units="us">UTC time of the sighting (microseconds since the Unix epoch).</field>
      <field type="int32_t" name="lat" units="degE7">Survivor latitude, WGS84.</field>
      <field type="int32_t" name="lon" units="degE7">Survivor longitude, WGS84.</field>
      <field type="float" name="heading" units="deg">Direction the survivor moves in, 0 = north, clockwise, [0, 360).</field>
      <field type="float" name="speed" units="m/s">Survivor speed; NaN if not known.</field>
      <field type="float" name="position_sigma" units="m">Standard deviation of the position; NaN if not known.</field>
      <field type="float" name="heading_sigma" units="deg">Standard deviation of the heading; NaN if not known.</field>
    </message>
    <message id="42501" name="SEARCH_STATUS">
      <description>What sarpilot is doing, at 1 Hz to the ground station.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time since sarpilot started.</field>
      <field type="uint8_t" name="phase" enum="SARPILOT_PHASE">Mission phase.</field>
      <field type="int32_t" name="lat" units="degE7">Vehicle latitude; INT32_MAX if not known.</field>
      <field type="int32_t" name="lon" units="degE7">Vehicle longitude; INT32_MAX if not known.</field>
      <field type="float" name="relative_alt" units="m">Vehicle altitude above home.</field>
      <field type="int32_t" name="search_lat" units="degE7">Latitude of the report being searched; INT32_MAX if none.</field>
      <field type="int32_t" name="search_lon" units="degE7">Longitude of the report being searched; INT32_MAX if none.</field>
      <field type="uint32_t" name="cells_searched">Distinct cells the camera has looked at in the current sweep: before a report the strategy acts on, the patrol's since the daemon started; from such a report on, the cells searched since the latest report (0 again at each new report).</field>
      <field type="uint32_t" name="reports_accepted">Observer reports accepted since start (a report the lawn-mower keeps without acting on it counts).</field>
      <field type="uint32_t" name="reports_rejected">Observer reports and commands rejected since start (invalid, unsigned, replayed, rate-limited).</field>
      <field type="uint32_t" name="detections">Detections received since start.</field>
      <field type="float" name="flight_time" units="s">Flight time of this mission.</field>
      <extensions/>
      <field type="uint32_t" name="area" units="m^2">Size of the search area flown; 0 until it is known.</field>
      <field type="uint32_t" name="area_cells">Cells of the search area that can be searched; 0 until it is known.</field>
    </message>
    <message id="42502" name="SAR_DETECTION">
      <description>A detection sarpilot asks the operator about, once a second while it is asked (and a STATUSTEXT when it starts). Answer with MAV_CMD_USER_2, param1 SARPILOT_OPERATOR_CONFIRM or SARPILOT_OPERATOR_REJECT, param2 the id.</description>
      <field type="uint32_t" name="id">The detection's id, unique in a mission (across restarts).</field>
      <field type="int32_t" name="lat" units="degE7">Estimated latitude of what was seen, WGS84.</field>
      <field type="int32_t" name="lon" units="degE7">Estimated longitude of what was seen, WGS84.</field>
      <field type="float" name="uncertainty" units="m">1-sigma horizontal uncertainty of the position.</field>
      <field type="uint32_t" name="class_id">What was seen: 0 a person, 1 a hot spot, others the detector's own.</field>
      <field type="float" name="confidence">The detector's confidence, [0, 1].</field>
      <field type="uint8_t" name="state" enum="SARPILOT_DETECTION_STATE">Where its question stands.</field>
    </message>
  </messages>
</mavlink>
