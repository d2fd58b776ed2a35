<!-- trilemma: one-way three-lane road along +x; lanes span y in [0, 9.6] (lane 1 is the middle lane). -->
<nodes>
    <node id="start" x="0" y="9.6" type="priority"/>
    <node id="end" x="1200" y="9.6" type="priority"/>
    <node id="depot0" x="0" y="-1000"/>
    <node id="depot1" x="60" y="-1000"/>
</nodes>
