<edges>
    <edge id="road" from="start" to="end" numLanes="3" speed="22.22"/>
    <edge id="depot" from="depot0" to="depot1" numLanes="1" speed="22.22"/>
</edges>
