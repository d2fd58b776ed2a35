<edges>
    <edge id="road" from="start" to="end" numLanes="2" speed="13.89"/>
    <edge id="depot" from="depot0" to="depot1" numLanes="1" speed="13.89"/>
</edges>
