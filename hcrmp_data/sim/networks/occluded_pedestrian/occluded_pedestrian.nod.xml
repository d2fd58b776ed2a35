<!-- occluded_pedestrian: urban one-way two-lane street along +x; lanes span y in [0, 6.4].
     Parked cars stand on the curb strip y in [-2.4, 0], outside the lanes (our geometry, see sim/scenarios.py). -->
<nodes>
    <node id="start" x="0" y="6.4" type="priority"/>
    <node id="end" x="800" y="6.4" type="priority"/>
    <node id="depot0" x="0" y="-1000"/>
    <node id="depot1" x="60" y="-1000"/>
</nodes>
