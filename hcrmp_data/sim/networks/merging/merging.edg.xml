<edges>
    <edge id="main_in" from="start" to="merge" numLanes="2" speed="25.0"/>
    <edge id="accel" from="merge" to="drop" numLanes="3" speed="25.0"/>
    <edge id="main_out" from="drop" to="end" numLanes="2" speed="25.0"/>
    <edge id="ramp" from="ramp0" to="merge" numLanes="1" speed="16.67" shape="100,-36 230,-3.5 300,0"/>
    <edge id="depot" from="depot0" to="depot1" numLanes="1" speed="25.0"/>
</edges>
